# SAC on the randomized arm (`arm3dof train-rl --algo sac --plants --config <this file>`), in
# rl-zoo3's layout (top-level key: the environment id). The rest is sac.yml; what differs:
#
# train_freq / gradient_steps: 2 gradient steps every 8 environment steps (an update-to-data
# ratio of 0.25, against 1 in sac.yml and SB3's default). The networks, not the environment,
# set SAC's speed, and their cost is the gradient steps per environment step; measured with
# `python benchmarks/bench_rl_plants.py --steps 1000` (1000 steps after 100 random ones, one
# torch thread, 2 shared cores under a load average of 5-7): train_freq 1 / gradient_steps 1
# 21-38 steps/s, 8 / 8 29, 8 / 2 84, 16 / 4 89, 16 / 2 133, 64 / 8 126. 0.25 is 3-4x the
# default's throughput; 0.125 would be faster still, but its sample efficiency on this task
# was not measured (no long runs on the shared CPU), and 0.25 keeps four times as many
# updates per episode as 0.125 for the 10 s episodes that each show a new arm.
#
# n_timesteps: 300 episodes of 10 s (1000 steps each): about 1 h at 84 steps/s.
Arm3DOF-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 1
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[64, 64])"
