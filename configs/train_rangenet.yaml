# RangeNet as shipped in curbnet/weights/rangenet.pt:  python train.py --config configs/train_rangenet.yaml
# then calibrate its curb score on the validation frames:
#   python -m curbnet.model.calibrate runs/train/rangenet/best.pt --out curbnet/weights/rangenet.pt
# CPU: the fit stops at 15 min (trainer.max_minutes); converting and rendering the data into a cold
# cache took another 8 min on the shared machine (23 min wall for the shipped run; 15 with the cache warm).
# Inputs that mean the same on any sensor (curbnet.model.inputs.CHANNELS); synthetic streets drawn
# from the "train" variation (curbnet.sim.scenarios.VARIATIONS: curbs 4-25 cm, crowns, cross-slopes,
# mounts 1.5-2.2 m tilted up to 2 deg, noise, beam dropout, reflectivity units, parking).
name: rangenet
out_dir: runs/train
seed: 0                         # synthetic training seeds: 0 + 1000 i + q (i scenario entry, q sequence)
resume: ""                      # "last" continues runs/train/rangenet/checkpoints/last.ckpt
export: ""                      # the calibrated checkpoint is written by curbnet.model.calibrate
model:
  widths: [16, 24, 32, 48]      # channels at W/2, W/4, W/8, W/16 (width-only downsampling)
  blocks: [0, 0, 1, 2]
data:
  pandaset_root: ""             # "" = $CURBNET_DATA/pandaset/002
  train_frames: "0-44"          # PandaSet 002 split: 00-44 train, 45-49 choose the best epoch and
  val_frames: "45-49"           # calibrate, 50-79 test, never seen in training (checked)
  test_frames: "50-79"
  sim_scenarios: [random, random, random, random, straight, curve, s-curve, intersection, parked-cars, driveways, parked-driveways]
  sim_sequences: 2
  sim_frames: 20
  sim_stride: 4                 # 5 scans per sequence, 110 synthetic scans
  sim_ratio: 0.5                # half the training samples are synthetic
  sim_variation: train
  sim_val_scenarios: [straight, curve, intersection, parked-driveways]
  sim_val_seed: 50000           # validation streets: seeds 50000 + 1000 i (the generalization set uses 90000+)
  samples_per_epoch: 256
  batch_size: 8
  cache_dir: runs/cache
augment:
  mirror_p: 0.5
  yaw_deg: 180.0                # any heading: 45 training frames of one street are few
  row_drop_p: 0.03
  intensity_scale: 0.3          # per-sample gain on the intensity ratio
  intensity_noise: 2.0          # (RangeNet: a tenth of it on the ratio)
  intensity_drop_p: 0.3         # 30 % of samples without intensity: the network must not lean on it
  crop_width: 464               # a quarter ring per sample: four times the steps per second
  curb_crop_p: 0.5              # half the crops centred on a curb cell (real curbs: ~5 cells a frame)
  z_shift_m: 0.0                # (points layout only)
loss:
  class_weight_power: 0.5
  max_class_weight: 20.0
  curb_loss: bce
  curb_pos_weight: 5.0
  curb_weight: 1.0
optim:
  lr: 0.003
  weight_decay: 0.0001
  warmup_epochs: 1
  by_time: true                 # anneal by max_minutes however busy the machine is (the schedule then
                                # depends on its speed: a rerun is not bit-identical)
trainer:
  max_epochs: 50
  max_minutes: 15.0
  accelerator: cpu
  devices: 1                    # cluster: devices 4, strategy ddp, num_nodes 2 (not tested here)
  strategy: auto
  num_nodes: 1
  threads: 1                    # 1: on a shared machine 2 OpenMP threads stall (4x slower measured here)
  precision: 32-true
  deterministic: true
  fast_dev_run: 0
  log_every_n_steps: 10
