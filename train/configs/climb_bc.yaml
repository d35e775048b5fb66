# PPO fine-tuning of a behaviour clone (train.py --bc-init wheels_only) on
# task "climb": smaller exploration noise and step size than climb.yaml, so
# that the first updates (with a value function still untrained) do not
# wash out the cloned gait.
ppo:
  env_kwargs: {task: climb}
  n_timesteps: 1000000
  n_envs: 1
  normalize: true
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  learning_rate: 1.0e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
