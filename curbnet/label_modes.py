"""What `--labels` may say (detect, bench, stream, the fleet bench): one place, light to import.

The CLI parsers import this before the detector stack (scipy, open3d, torch) loads."""

LABEL_MODES = ("gt", "model", "none")
LABELS_HELP = ("model: the hybrid, RangeNet's classes and curb score on raw scans; gt: the paper's mode, "
               "ground-truth labels; none: raw scans without the network, the geometric stages on the "
               "ground model's split (a third of the hybrid's time, and as good on the streets no tuning "
               "saw: docs/results.md)")
