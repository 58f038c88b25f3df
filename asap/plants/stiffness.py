"""The nominal stiffness of the elastic rods (:class:`asap.ElasticRod`, :class:`asap.plants.MujocoRod`).

Both plants take these as their defaults; a rod of another material passes its own.
"""

__all__ = ["EA", "EI"]

#: Stretching stiffness EA [N] of an elastic rod unless told otherwise.
EA = 1e4
#: Bending stiffness EI [N m^2] of an elastic rod unless told otherwise.
EI = 1.0
