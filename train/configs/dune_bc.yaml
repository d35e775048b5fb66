# PPO fine-tuning of a behaviour clone of full throttle on task "dune" with the
# slope range proposed in docs/rl.md (12-18 deg; the task's own 18-25 deg is
# climbed by no control of rover4, scripted or learned). Full throttle climbs
# 17 of the 20 seeded episodes at 12-18 deg; a policy can only beat it by
# traction control per wheel, so the recipe is the one that beat wheels_only
# on climb (train/configs/climb_bc_explore.yaml): small exploration around a
# clone fitted past the action bound (bc_bound_sigmas), the actor frozen while
# the value function learns the clone's returns, small steps stopped at a KL
# of 0.02. The reward's weights are the task's.
ppo:
  env_kwargs:
    task: dune
    randomize: {slope_angle: [12.0, 18.0], k_phi_scale: [0.8, 1.25], cohesion_scale: [0.5, 1.5],
                friction_angle: [26.0, 30.0]}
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
  bc_bound_sigmas: 3.0
  critic_warmup_steps: 10000
