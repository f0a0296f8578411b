"""The leg as a picture: one scene description, its 2D side view and animation, the live view."""
