"""Network code that both the policy and the dataset tools run: the torchvision-layout ResNet (``resnet``) and the
bfloat16 CPU tracing (``bf16``).

It sits below ``policy`` and ``stick_data`` and imports neither, so the gripper labeler can use the policy's
backbone without the dataset tools depending on the policy.
"""
