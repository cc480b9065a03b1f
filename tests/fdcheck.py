"""Central finite differences shared by the derivative tests."""

import numpy as np


def central_differences(fun, z, h):
    """∂fun/∂z column by column, with steps h·max(1, |z_i|); the last axis indexes z."""
    cols = []
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = h * max(1.0, abs(z[i]))
        cols.append((fun(z + e) - fun(z - e)) / (2 * e[i]))
    return np.stack(cols, axis=-1)
