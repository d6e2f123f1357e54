"""Stage placeholder: see the open issue for sim; nothing is implemented here yet."""
