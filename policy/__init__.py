"""Stage placeholder: see the open issue for policy; nothing is implemented here yet."""
