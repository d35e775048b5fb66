# PPO on task "traverse" started from a behaviour clone of the scripted half
# throttle (train.py --bc-init constant_drive_half). The reward's weights are
# the task's: undiscounted they favour slow driving (the progress terms sum to
# the distance whatever the speed, the energy term falls with the throttle),
# and a constant throttle of 0.4 scores higher than 0.5 (72.5-73.3 against
# 70.2-71.0 on seeds 1000-1001; 0.3 misses the goal within 20 s). So the
# horizon is the whole episode (gamma 0.999: 50 s > the 20 s limit), the
# exploration is small around the clone (std e^-2 = 0.14 of the throttle
# range) and the actor is frozen while the value function learns the clone's
# returns (critic_warmup_steps), with each update stopped at a KL of 0.02.
ppo:
  env_kwargs: {task: traverse}
  n_timesteps: 2000000
  n_envs: 1
  normalize: true
  policy: MlpPolicy
  n_steps: 2048
  batch_size: 256
  n_epochs: 10
  learning_rate: 1.0e-4
  gamma: 0.999
  gae_lambda: 0.98
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.02
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
  critic_warmup_steps: 20000
