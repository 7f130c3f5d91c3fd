"""design: robust low-order controllers from a sysid model and its uncertainty weight.

Built on sysid's python-control models; to be filled by the Q-parametrisation and PI-reduction work.
"""
