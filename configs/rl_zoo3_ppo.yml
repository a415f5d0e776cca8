# rl-zoo3 hyperparameters for the cell env (docs/training.md#rl-zoo3):
#   python -m rl_zoo3.train --algo ppo --env hri_env/IiwaCell-v3 --gym-packages hri_env \
#       --conf-file configs/rl_zoo3_ppo.yml
# MultiInputPolicy: the observation is a Dict (rl-zoo3's default MlpPolicy crashes on it).
# VecNormalize only on the Box keys ('visible' is MultiBinary); rewards stay raw.
# The reward is task progress only: for cost-aware training use hri-env train.
hri_env/IiwaCell-v3: &cell
  policy: 'MultiInputPolicy'
  n_timesteps: !!float 2e5
  n_envs: 2
  normalize: "{'norm_obs': True, 'norm_reward': False, 'norm_obs_keys': ['closing_speed_mps', 'distances_m', 'keypoint_age_s', 'robot_closing_speed_mps', 'robot_speed_fraction', 'stop_time_s', 'stop_travel_m', 'time_s']}"
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  learning_rate: !!float 3e-4
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=[128, 128])"

hri_env/IiwaCellContinuous-v3:
  <<: *cell
