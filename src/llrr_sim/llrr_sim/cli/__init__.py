"""The ``llrr`` command: everyday actions on the twin without ros2cli, and the demo."""
