"""The tuners of the thesis's two controllers.

:mod:`~arm3dof.tuning.pid`: the PID gains by genetic algorithm (PIDGA, section 4.4);
:mod:`~arm3dof.tuning.mpc`: the MPC's omega0 under a torque bound (Table 4.1).
"""
