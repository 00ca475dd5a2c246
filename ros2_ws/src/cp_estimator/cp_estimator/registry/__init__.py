"""What the product is told about the world, read once from YAML (no ROS, no science beyond a
prior): ``bridges`` (this: one registry of bridge ids with span, joints and prior knowledge of
f1, and the prior f1 with its prediction interval) and ``vehicles`` (another engineer adds
vehicles.py). Below ``crossing`` in the layering: the segmentation and gnss read it."""
