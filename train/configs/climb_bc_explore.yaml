# PPO fine-tuning of a behaviour clone of wheels_only on task "climb", with
# exploration that the climb survives. Measured with the scripted
# wheels_only controller (docs/rl.md): Gaussian action noise of std 0.05
# alone turns 4/4 successes into 1/4 — on the body servos (position
# targets: the segments jitter) and on the wheels (a full-throttle command
# clipped at 1 drops below it half of the time; throttle 0.95 fails at the
# middle axle). So: the servos explore with std e^-7 (~0.001), the wheels
# with e^-3 (0.05) around a clone fitted past the bound (bc_bound_sigmas:
# saturated demonstrations are fitted at 1 + 3 std), and for the first 20 k
# steps only the value function learns (critic_warmup_steps).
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
  log_std_by_actuator: {seg_: -7.0}
  bc_bound_sigmas: 3.0
  critic_warmup_steps: 20000
