# Experiment: RangeNet as shipped, plus per-class intensity matching of the synthetic scans.
# python train.py --config configs/train_rangenet_matched.yaml
name: rangenet_matched
out_dir: runs/train
seed: 0
resume: ""                      # "last" continues runs/train/rangenet/checkpoints/last.ckpt
export: runs/train/rangenet_matched/exported.pt
model:
  widths: [16, 24, 32, 48]      # channels at W/2, W/4, W/8, W/16 (width-only downsampling)
  blocks: [0, 0, 1, 2]
data:
  pandaset_root: ""             # "" = $CURBNET_DATA/pandaset/002
  train_frames: "0-44"          # PandaSet 002 split: 00-44 train, 45-49 choose the best epoch,
  val_frames: "45-49"           # 50-79 test, never seen in training (checked)
  test_frames: "50-79"
  sim_scenarios: [random, random, random, random, straight, curve, s-curve, intersection, parked-cars, driveways]
  sim_sequences: 2
  sim_frames: 20
  sim_stride: 4                 # 5 scans per sequence, 100 synthetic scans
  sim_ratio: 0.4                # 40 % of training samples are synthetic
  sim_intensity_match: true    # synthetic intensities mapped per class onto the real training frames
  samples_per_epoch: 256
  batch_size: 8
  cache_dir: runs/cache
augment:
  mirror_p: 0.5
  yaw_deg: 180.0               # any heading: 45 training frames of one street are few
  row_drop_p: 0.03
  intensity_scale: 0.15
  intensity_noise: 2.0
  crop_width: 464               # a quarter ring per sample: four times the steps per second
  curb_crop_p: 0.5              # half the crops centred on a curb cell (real curbs: ~5 cells a frame)
  z_shift_m: 0.2                # sensor height jitter (PandaSet road ~2.2 m below the sensor, sim 2.0 m)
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
trainer:
  max_epochs: 43                # the shipped run reached epoch 43 in its 16 minutes: same steps
  max_minutes: 60.0
  accelerator: cpu
  devices: 1                    # cluster: devices 4, strategy ddp, num_nodes 2 (not tested here)
  strategy: auto
  num_nodes: 1
  threads: 2
  precision: 32-true
  deterministic: true
  fast_dev_run: 0
  log_every_n_steps: 10
