import pytest

from fish_dynamics_sim import dynamics_numba

BACKENDS = ['numpy'] + (['numba'] if dynamics_numba.AVAILABLE else [])


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param
