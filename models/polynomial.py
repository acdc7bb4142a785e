"""Inputs that are polynomials over a communication step: u(t_n + s) = u + sum_k d_k s^k / k!, the input
derivatives d_k of order k = 1 .. POLY_DEGREE given at the step's start (FMI 2 fmi2SetRealInputDerivatives)."""

POLY_DEGREE = 3  # the highest input derivative order a polynomial step takes


def taylor_at(value, derivatives, s):
    """The polynomial value + sum_k derivatives[k-1] s^k / k! and its time derivative at s (Horner's form;
    arrays work elementwise). With derivatives = [d1] the value is value + s d1 exactly."""
    total, rate = 0.0, 0.0
    for k in range(len(derivatives), 0, -1):
        total = derivatives[k - 1] + s / (k + 1) * total
        rate = derivatives[k - 1] + s / k * rate
    return value + s * total, rate
