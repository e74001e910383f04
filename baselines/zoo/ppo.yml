# RL Baselines3 Zoo hyperparameters: PPO on the uuv_gym environments.
# The settings of baselines/train_residual.py --algo ppo and baselines/train_gains.py:
# 16 envs, VecNormalize (observations and rewards, clip 10, gamma 0.99), 64x64 networks,
# 1 M steps (the paper-rl budget), the environments' default random scenario mix.
#
#   python -m rl_zoo3.train --algo ppo --env uuv_gym/TrackResidual-v0 \
#       --gym-packages uuv_gym --conf-file baselines/zoo/ppo.yml
#
# rl_zoo3 steps 16 single envs in a DummyVecEnv (not the native batch).
uuv_gym/TrackResidual-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5, ortho_init=True)"
  env_kwargs:
    scenario: random
    decision_period: 1.0
    max_episode_steps: 600
    baseline: opsmc_do
    residual_scale: 2000.0

uuv_gym/TrackGains-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5, ortho_init=True)"
  env_kwargs:
    scenario: random
    decision_period: 1.0
    max_episode_steps: 600
    baseline: opsmc_do
    gain_range: 4.0
