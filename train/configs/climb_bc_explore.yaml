# PPO fine-tuning of a behaviour clone of wheels_only on task "climb", with
# exploration that the climb survives. Measured with the scripted
# wheels_only controller (docs/rl.md): Gaussian action noise of std 0.05
# alone turns 4/4 successes into 1/4 — on the body servos (position
# targets: the segments jitter) and on the wheels (a full-throttle command
# clipped at 1 drops below it half of the time; throttle 0.95 fails at the
# middle axle). So: the servos explore with std e^-5 (~0.007), the wheels
# with e^-3 (0.05) around a clone fitted past the bound (bc_bound_sigmas:
# saturated demonstrations are fitted at 1 + 3 std), and for the first 20 k
# steps only the value function learns (critic_warmup_steps). A first try
# with the servos at e^-7 and no KL limit kept the clone's ~80 % success
# through the warm-up and lost it at the first actor updates (Adam moves the
# servo means by tens of their tiny std per rollout): hence servos at e^-5,
# a lower learning rate, and target_kl stopping each update early.
ppo:
  env_kwargs: {task: climb}
  n_timesteps: 1000000
  n_envs: 1
  normalize: true
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-5
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.02
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
  log_std_by_actuator: {seg_: -5.0}
  bc_bound_sigmas: 3.0
  critic_warmup_steps: 20000
