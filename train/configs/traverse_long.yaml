# PPO on task "traverse" with a long horizon. With the default gamma 0.99
# (a 5 s horizon at 20 Hz) the policy converged to full throttle: arriving
# early is worth more to it than the energy saved. Undiscounted, the reward
# favours half throttle (return 72.8 against 57.6: the progress terms sum to
# the same distance whatever the speed, the energy term halves). gamma 0.998
# is a 25 s horizon, longer than a half-throttle episode (11 s).
ppo:
  env_kwargs: {task: traverse}
  n_timesteps: 2000000
  n_envs: 2
  normalize: true
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.998
  gae_lambda: 0.98
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -0.5}
