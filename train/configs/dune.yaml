# Hyperparameters for LooseSoilRover-v0, task "dune" (rover4 up an 18-25 deg loose-sand slope; rl-baselines3-zoo style:
# one block per algorithm; env_kwargs go to gymnasium.make).
ppo:
  env_kwargs: {task: dune}
  n_timesteps: 400000
  n_envs: 2
  normalize: true            # VecNormalize (observations and rewards)
  policy: MlpPolicy
  n_steps: 512               # per env: 1024 transitions per update with 2 envs
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -0.5}
sac:
  env_kwargs: {task: dune}
  n_timesteps: 100000
  n_envs: 2
  normalize: false
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  policy_kwargs: {net_arch: [128, 128]}
