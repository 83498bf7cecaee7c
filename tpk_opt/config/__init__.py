"""What a launcher is and what it is given: the validated configuration (``params``), its keys and
ranges, the ball valve and motor, the sea (depth <-> pressure), the tolerance box, and the table
file format."""
