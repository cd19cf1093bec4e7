"""The robot's model as printed in the paper: the 2x2 transfer-function matrix of eq. (39)."""

__all__ = ["robot_transfer_matrix"]


def robot_transfer_matrix():
    """Return ``(num, den)`` of the robot model, eq. (39), as printed.

    Coefficients are highest power first. The paper writes the leading
    denominator coefficient ``5.25e - 5`` (that is ``5.25e-5``); ``G12`` and
    ``G21`` have numerators ending in ``s^2`` (two zeros at the origin, so
    zero DC gain) and 10th-order denominators; ``G11`` and ``G22`` have 9th
    over 12th order with DC gain ``7.6e8 / 7.6e8 = 1``.

    Returns
    -------
    num, den : list of list of list of float
        2x2 nested lists: ``num[i][j]`` and ``den[i][j]`` describe
        ``G_{i+1, j+1}(s)``.
    """
    g11_num = [0.16, 14.51, 578.2, 1.392e4, 2.26e5, 2.58e6, 2.09e7, 1.17e8, 4.21e8, 7.6e8]
    g11_den = [5.25e-5, 0.01463, 0.91, 31.2, 714.1, 1.19e4, 1.45e5, 1.4e6, 1.01e7, 5.7e7, 2.3e8, 5.9e8, 7.6e8]
    g12_num = [-0.022, -3.24, -88.3, -1347, -1.06e4, -4.52e4, 0.0, 0.0]
    g12_den = [5.25e-5, 0.014, 0.72, 20, 363, 4645, 4.3e4, 2.9e5, 1.4e6, 4.18e6, 6.323e6]
    g21_num = [-0.16, -8.7, -194, -2498, -1.78e4, -6.64e4, 0.0, 0.0]
    g21_den = [5.25e-5, 0.014, 0.67, 17.9, 316, 3963, 3.6e4, 2.42e5, 1.1e6, 3.5e6, 5.3e6]
    g22_num = [0.027, 4.95, 264, 7394, 1.3e5, 1.69e6, 1.5e7, 9.4e7, 3.8e8, 7.6e8]
    g22_den = [5.25e-5, 0.014, 0.9, 31, 714.1, 1.19e4, 1.48e5, 1.4e6, 1.04e7, 5.7e7, 2.3e8, 5.9e8, 7.6e8]
    num = [[g11_num, g12_num], [g21_num, g22_num]]
    den = [[g11_den, g12_den], [g21_den, g22_den]]
    return [[list(map(float, c)) for c in row] for row in num], [[list(map(float, c)) for c in row] for row in den]
