# The paper's augmentation plus what changes on another day in a home (policy/augment.py says what each models):
# `policy-train --config-name cpu augment=another_day`. Each operation below is applied to a sample with
# probability another_day_p; the strengths are sized to the changes a home sees (half a stop of exposure, a
# lamp from 2700 K to 6500 K, a cast shadow, glossy fronts that read the LiDAR far).
another_day_p: 0.5
exposure: 0.5            # stops
white_balance: 0.15      # stops of red and of blue, each
colour_temperature: 0.3  # stops, red against blue
relight: 0.3             # std of the smooth log2 gain field
shadow: 0.6              # darkest share of a cast shadow
jpeg: 0.5                # quality down to 55
shift: 0.03              # of the side
depth_noise: 0.02        # relative
depth_dropout: 0.25      # share of the frame read as no depth
depth_far: 1.0           # metres farther, at most
