# The detector with Patchwork++ (pypatchworkpp 1.4.1) as its ground model instead of the per-column
# walk: measured against it in README (Ground model); every other key as in configs/default.yaml.
ground:
  method: patchwork
