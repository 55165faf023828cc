# A person: one stimulation channel on the biceps through a RehaStim (stimulator=rehastim1|rehastim2), elbow angle
# from two BNO055 IMUs. The controller is prepared on the vertical arm model fitted to the person (fesrl/real_session.py).
# Without hardware: run `fesrl emulate stimulator=rehastim1` and paste the overrides it prints, or run the same recipe
# against a simulated person at full speed: stimulator=sim person=population person.seed=K (no devices, no ptys).
defaults:
  - /schema/scenario@_here_: real
  - _self_
name: real
model: vertical              # the simulated scenario that models the person: its task, test trajectories, PID gains,
                             # pre-training and identification; the plant is the stimulator's: a device (rehastim1|2,
                             # or their emulators) or a simulated volunteer (stimulator=sim)
env:                         # the model of the person (`person`, with its two identified values: strength and
                             # threshold) used for pre-training / PID tuning; with stimulator=sim, `person` is the
                             # simulated volunteer and the model is person=nominal
  control_period_s: 0.1      # the controller acts at 10 Hz, as on the simulated arm; each action is held over
                             # whole ticks of the hardware loop (loop_period_s) (docs/sim_to_real.md)
  stimulation_change_weight: 32.0  # reward cost on mean|a[t] - a[t-1]| (the simulated arm's default: 2): on a
                             # person's delayed, noisy angle a weight of 2 learns a limit cycle, 32 a smooth policy
                             # (docs/sim_to_real.md "The stimulation-change weight")
                             # (episode_s: the random pre-training episodes in simulation; fesrl.config_schema)
  target_preview_s: [0.3, 0.8]  # the prescribed target 0.3 s and 0.8 s ahead in the observation (the simulated
                             # scenarios: [], the paper's observation): a session's test trajectories are known in
                             # advance (docs/sim_to_real.md "The target preview")
loop_period_s: 0.02          # 50 Hz hardware loop on the monotonic clock: each tick re-sends the held intensity,
                             # checks the angle's age and the operator's stop
sensor:
  upper_arm_port: /dev/ttyUSB1   # BNO055 on the upper arm (UART, 115200 8N1)
  forearm_port: /dev/ttyUSB2     # BNO055 on the forearm
  reference_angle_deg: 30.0  # goniometer reading of the relaxed arm, held still for the IMU alignment (deg)
  axis: [0.0, 0.0, 1.0]      # elbow axis in the forearm sensor's frame (strap the sensor's z along the axis)
  alignment_samples: 50    # static samples averaged for the IMU alignment
  rate_hz: 100.0             # background IMU reading rate (the BNO055 fuses at 100 Hz)
  max_sample_age_s: 0.1      # an angle older than this at a control tick stops stimulation (s)
  timeout_s: 0.03            # one sensor read must answer within this (s; a BNO055 answers in ~2 ms); a late one is
                             # retried, so at most half of max_sample_age_s: a retry fits before the angle is stale
staircase:                   # open-loop staircase recorded for identification (normalised intensities)
  levels: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.4, 0.2, 0.0]
  hold_s: 3.0
  rest_s: 2.0
identification:
  max_evaluations: 120       # CMA-ES evaluations fitting strength and recruitment threshold
finetune:
  episodes: 5                # SAC-GRU episodes on the person after pre-training (controller.train.episodes)
  episode_s: 90.0
  updates_per_episode: null  # SAC updates after each episode on the person; null: controller.agent.updates_per_episode
  pretraining_episodes_kept: null  # pre-training episodes left in the replay when fine-tuning starts; null: all
test_trajectories: [ramp, square_70_20]
