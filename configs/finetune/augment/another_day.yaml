# The paper's augmentation plus what changes on another day in a home (policy/augment.py says what each models):
# `policy-train --config-name cpu augment=another_day`. Each operation below is applied to a sample with
# probability another_day_p (or its own, under probability); the strengths are sized to the changes a home sees
# (half a stop of exposure, a lamp from 2700 K to 6500 K, a cast shadow and a day without one, a dark room,
# glossy fronts that read the LiDAR far).
another_day_p: 0.5
exposure: 0.5            # stops
white_balance: 0.15      # stops of red and of blue, each
colour_temperature: 0.3  # stops, red against blue
relight: 0.3             # std of the smooth log2 gain field
shadow: 0.6              # darkest share of a cast shadow
diffuse: 0.6             # largest share of the way shadows are lifted to the lit level (log luminance)
darkness: 5.0            # stops darker, at most
jpeg: 0.5                # quality down to 55
shift: 0.03              # of the side
depth_noise: 0.02        # relative
depth_dropout: 0.25      # share of the frame read as no depth
depth_far: 1.0           # metres farther, at most
probability:
  darkness: 0.25         # a dark room on one sample in four: the depth must carry the task then, the colour most days
