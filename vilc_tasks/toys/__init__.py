"""Small analytic systems in the vilc env contract, for fast tests and agent checks.

They are toys *in addition to* the simulator tasks: same observation layout,
same pure reward, same agent protocol, but seconds instead of minutes.
"""
