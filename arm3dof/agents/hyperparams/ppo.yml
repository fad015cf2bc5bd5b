# PPO on Arm3DOF-v0, in rl-zoo3's layout (top-level key: the environment id).
# Used by `arm3dof train-rl --algo ppo`; see reports/rl/README.md for how it was chosen.
Arm3DOF-v0:
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64])"
