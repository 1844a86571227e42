"""uavcert: safety verification of reactive UAV controllers with barrier certificates.

Conventions used throughout the package:

- A state is ``s = (x, y, psi)``: position x, y in metres and heading psi in radians,
  measured from the +Y axis, positive to the left (towards -X). The heading vector is
  ``(-sin psi, cos psi)``.
- Batches of states are ``(n, 3)`` float64 arrays with the batch axis first.
- A ray that hits nothing reads ``inf``; the controller masks such rays explicitly.
- Polynomial barriers and models use normalised states ``z = (s - center) / half_width``
  of the domain box, so ``z`` lies in ``[-1, 1]^3`` on the domain.
"""

import importlib
import importlib.util
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names as type checkers see them; at run time __getattr__ imports each on first use
    from uavcert.campaign import CampaignConfig as CampaignConfig
    from uavcert.campaign import campaign_statistics as campaign_statistics
    from uavcert.campaign import load_campaign as load_campaign
    from uavcert.campaign import run_campaign as run_campaign
    from uavcert.campaign import tune as tune
    from uavcert.certificate import read_certificate as read_certificate
    from uavcert.certificate import write_certificate as write_certificate
    from uavcert.controller import CONTROL_LAWS as CONTROL_LAWS
    from uavcert.controller import nearest_yaw_rate as nearest_yaw_rate
    from uavcert.controller import optical_flow_yaw_rate as optical_flow_yaw_rate
    from uavcert.controller import range_weight as range_weight
    from uavcert.controller import reactive_yaw_rate as reactive_yaw_rate
    from uavcert.controller import yaw_rate as yaw_rate
    from uavcert.engine import BarrierResult as BarrierResult
    from uavcert.engine import BarrierStatus as BarrierStatus
    from uavcert.engine import find_barrier as find_barrier
    from uavcert.errors import CertificateError as CertificateError
    from uavcert.errors import ScenarioError as ScenarioError
    from uavcert.errors import SolverError as SolverError
    from uavcert.errors import UavcertError as UavcertError
    from uavcert.fit import fit_closed_loop as fit_closed_loop
    from uavcert.forests import random_forest as random_forest
    from uavcert.gains import ControllerParams as ControllerParams
    from uavcert.model import FitOptions as FitOptions
    from uavcert.model import RationalModel as RationalModel
    from uavcert.options import VerifyOptions as VerifyOptions
    from uavcert.pipeline import verify as verify
    from uavcert.polynomial import Normalization as Normalization
    from uavcert.polynomial import Polynomial as Polynomial
    from uavcert.recheck import check_certificate as check_certificate
    from uavcert.results import Verification as Verification
    from uavcert.results import VerifyStatus as VerifyStatus
    from uavcert.scenario import Scenario as Scenario
    from uavcert.scenario import builtin_names as builtin_names
    from uavcert.scenario import load_scenario as load_scenario
    from uavcert.scenario import scenario_from_dict as scenario_from_dict
    from uavcert.sensing import cast_rays as cast_rays
    from uavcert.simulate import Outcome as Outcome
    from uavcert.simulate import SafeSetEstimate as SafeSetEstimate
    from uavcert.simulate import SimulateOptions as SimulateOptions
    from uavcert.simulate import SimulationResult as SimulationResult
    from uavcert.simulate import closed_loop_field as closed_loop_field
    from uavcert.simulate import estimate_safe_fraction as estimate_safe_fraction
    from uavcert.simulate import simulate as simulate

__all__ = [
    "CONTROL_LAWS",
    "CampaignConfig",
    "ControllerParams",
    "campaign_statistics",
    "load_campaign",
    "nearest_yaw_rate",
    "optical_flow_yaw_rate",
    "run_campaign",
    "tune",
    "yaw_rate",
    "BarrierResult",
    "BarrierStatus",
    "CertificateError",
    "FitOptions",
    "RationalModel",
    "Verification",
    "VerifyOptions",
    "VerifyStatus",
    "check_certificate",
    "find_barrier",
    "fit_closed_loop",
    "read_certificate",
    "verify",
    "write_certificate",
    "Normalization",
    "Outcome",
    "Polynomial",
    "SafeSetEstimate",
    "Scenario",
    "ScenarioError",
    "SimulateOptions",
    "SimulationResult",
    "SolverError",
    "UavcertError",
    "builtin_names",
    "cast_rays",
    "closed_loop_field",
    "estimate_safe_fraction",
    "load_scenario",
    "random_forest",
    "range_weight",
    "reactive_yaw_rate",
    "scenario_from_dict",
    "simulate",
]

__version__ = "0.1.0"

_EXPORTS = {
    "CampaignConfig": "uavcert.campaign",
    "campaign_statistics": "uavcert.campaign",
    "load_campaign": "uavcert.campaign",
    "run_campaign": "uavcert.campaign",
    "tune": "uavcert.campaign",
    "check_certificate": "uavcert.recheck",
    "read_certificate": "uavcert.certificate",
    "write_certificate": "uavcert.certificate",
    "CONTROL_LAWS": "uavcert.controller",
    "nearest_yaw_rate": "uavcert.controller",
    "optical_flow_yaw_rate": "uavcert.controller",
    "range_weight": "uavcert.controller",
    "reactive_yaw_rate": "uavcert.controller",
    "yaw_rate": "uavcert.controller",
    "CertificateError": "uavcert.errors",
    "ScenarioError": "uavcert.errors",
    "SolverError": "uavcert.errors",
    "UavcertError": "uavcert.errors",
    "fit_closed_loop": "uavcert.fit",
    "random_forest": "uavcert.forests",
    "FitOptions": "uavcert.model",
    "RationalModel": "uavcert.model",
    "BarrierResult": "uavcert.engine",
    "BarrierStatus": "uavcert.engine",
    "Verification": "uavcert.results",
    "VerifyOptions": "uavcert.options",
    "VerifyStatus": "uavcert.results",
    "find_barrier": "uavcert.engine",
    "verify": "uavcert.pipeline",
    "Normalization": "uavcert.polynomial",
    "Polynomial": "uavcert.polynomial",
    "ControllerParams": "uavcert.gains",
    "Scenario": "uavcert.scenario",
    "builtin_names": "uavcert.scenario",
    "load_scenario": "uavcert.scenario",
    "scenario_from_dict": "uavcert.scenario",
    "cast_rays": "uavcert.sensing",
    "Outcome": "uavcert.simulate",
    "SafeSetEstimate": "uavcert.simulate",
    "SimulateOptions": "uavcert.simulate",
    "SimulationResult": "uavcert.simulate",
    "closed_loop_field": "uavcert.simulate",
    "estimate_safe_fraction": "uavcert.simulate",
    "simulate": "uavcert.simulate",
}
"""The module of each public name: ``import uavcert`` imports none of them (PEP 562).

So ``import uavcert.check`` or ``import uavcert.exact`` loads no pydrake; ``uavcert.verify``
imports :mod:`uavcert.pipeline` (and pydrake) when first used.
"""


def __getattr__(name: str) -> Any:
    """``uavcert.<name>``: a public name from its module, or a submodule, imported on first use."""
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value
    if not name.startswith("__") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package's module type: a submodule never hides the public name it shares.

    The import system binds each submodule on its package once loaded; ``uavcert.simulate``
    is both a submodule and the function :func:`uavcert.simulate.simulate`, and stays the
    function, whoever imports the submodule first.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
