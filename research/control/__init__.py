"""The paper's core controller (Sec. 4-5.1): stance torso stabilization, orbital-energy foot
placement, swing-leg inverse kinematics and the gait phases, batched in torch."""
