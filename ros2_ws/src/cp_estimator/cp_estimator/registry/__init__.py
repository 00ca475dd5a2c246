"""What the product is told about the world, read once from YAML (no ROS):

- ``bridges``   one registry of bridge ids: span, joints (entry/exit), prior knowledge of f1, and
                the prior f1 with its prediction interval; read by the segmentation and gnss, so
                it sits below ``crossing``;
- ``vehicles``  per vehicle id (namespace) its wheelbase, body and axles, built into the
                crossing's vehicle dataclasses, so it sits above ``crossing``.
"""
