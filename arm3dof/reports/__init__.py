"""``arm3dof report``: the section runner, the committed inputs, ``--check`` and one module per section."""
