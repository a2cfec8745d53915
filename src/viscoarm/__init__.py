"""viscoarm: human-like viscoelastic control of a two-link robot arm.

Reference implementation of "Nonlinear Intelligent Control of Two Link Robot Arm by
Considering Human Voluntary Components" (MDPI 2022). Data flows one way:
parameters -> models -> equipment and controllers -> closed loop -> experiments -> report.
"""
__version__ = "0.1.0"
