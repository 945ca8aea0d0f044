"""The paper's block diagram, one module per stage, in order (`CurbDetector` is the loop over them):

1. `roi`: the region of interest, and the on/off-road split of its cells;
2. `road_angles`: the directions the road leaves the ego in (beam model + toe-finding), which say
   left from right and an intersection from a street;
3. `features`: curb feature points along the rings and across them (height step, foot,
   smoothness, continuity);
4. `registration`: the ego motion between frames from the off-road points, which moves the
   candidate queue (`queue`) and the tracks into the current frame;
5. `fitting`: a RANSAC quadratic per side over the queued candidates;
6. `tracking`: a Kalman filter on each side's (a, b, c), paused at intersections.

and, beside the paper's diagram, `memory`: the curb points found in the last frames (moved by the
ego motion) mark this frame's on-road cells near them; the fits never see it.

Each stage is plain functions over arrays with a typed config of its own; only the queue and the
tracker (and the memory) hold state.
"""
