# The generalization table (issue 11): data that neither training nor any threshold choice touched.
#   python evaluate.py --config configs/evaluate_generalization.yaml
# - synthetic streets the CNN never saw, seeds 90000+ (training 0-10001, validation 50000-53000), of
#   the "unseen" variation: every scene and sensor parameter outside the training ranges (curbs
#   26-32 cm, crowns 13-16 cm, cross-slopes 4.5-6 %, mounts 2.25-2.4 m tilted 2-2.5 deg, 3.5-4.5 cm
#   range noise, 5-8 % beams missing, another reflectivity unit); one block per street
# - PandaSet 002 test frames 50-79 (training 00-44, validation 45-49)
# - the SemanticKITTI frame (HDL-64E: another sensor, mounting and intensity unit)
data: ""
split: test
test_frames: "50-79"
synthetic: true
sim_scenarios: [curve, parked-driveways, intersection]
sim_frames: 20
sim_seed: 90000
sim_variation: unseen
sim_per_scenario: true
kitti: true
methods: [seed, hybrid, hybrid_no_score, hybrid_no_ground, hybrid_no_classes, ground_only]
checkpoint: ""
detector_config: ""
max_range: 30.0
threads: 2
out_dir: runs/evaluate_generalization
report: true
progress: true
