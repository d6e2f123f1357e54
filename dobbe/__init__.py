"""The end-to-end loop across the stages (``dobbe demo``): simulated demos -> dataset -> policy -> evaluation."""
