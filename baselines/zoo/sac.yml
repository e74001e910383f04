# RL Baselines3 Zoo hyperparameters: SAC on the residual environment.
# The settings of baselines/train_residual.py --algo sac: 4 envs, VecNormalize
# (observations and rewards, clip 10, gamma 0.99), 64x64 networks, 8 gradient steps per 4 vector steps, 150 k steps (the paper-rl budget), the
# environment's default random scenario mix.
#
#   python -m rl_zoo3.train --algo sac --env uuv_gym/TrackResidual-v0 \
#       --gym-packages uuv_gym --conf-file baselines/zoo/sac.yml
uuv_gym/TrackResidual-v0:
  n_envs: 4
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 4
  gradient_steps: 8
  learning_starts: 2000
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    scenario: random
    decision_period: 1.0
    max_episode_steps: 600
    baseline: opsmc_do
    residual_scale: 2000.0
