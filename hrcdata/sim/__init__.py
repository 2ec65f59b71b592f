"""PyBullet work cells with exact ground truth."""
