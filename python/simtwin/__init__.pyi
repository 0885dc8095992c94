from os import PathLike
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Tuple, Union

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.vector import AutoresetMode

from ._simtwin import HAS_RERUN as HAS_RERUN
from ._simtwin import OBS_DIM as OBS_DIM
from ._simtwin import PARAM_FIELDS as PARAM_FIELDS
from ._simtwin import Batch as Batch

ENV_ID: str

F32 = npt.NDArray[np.float32]
Bools = npt.NDArray[np.bool_]
Config = Union[str, PathLike, Dict[str, Any], None]
Seed = Union[int, Sequence[Optional[int]], None]

def load_config(path: Optional[Union[str, PathLike]] = None) -> Dict[str, Any]: ...

class StepBuffers:
    obs: F32
    final_obs: F32
    reward: F32
    terminated: Bools
    truncated: Bools
    info: Dict[str, np.ndarray]
    def __init__(self, env: "VecEnv") -> None: ...

class VecEnv(gym.vector.VectorEnv):
    metadata: ClassVar[Dict[str, Any]]
    autoreset_mode: AutoresetMode
    episode_steps: int
    control_dt: float
    engine: str
    dof_names: List[str]
    body_names: List[str]
    def __init__(
        self,
        num_envs: int = 1024,
        backend: str = "cpu",
        adapter: str = "hardware",
        config: Config = None,
        preset: Optional[str] = None,
        seed: int = 0,
        render_mode: Optional[str] = None,
        rerun_path: Optional[Union[str, PathLike]] = None,
        rerun_connect: Optional[str] = None,
        rerun_envs: int = 4,
        autoreset_mode: AutoresetMode = ...,
        max_episode_steps: Optional[int] = None,
    ) -> None: ...
    @property
    def batch(self) -> Batch: ...
    @property
    def config(self) -> Dict[str, Any]: ...
    @property
    def episode(self) -> npt.NDArray[np.uint32]: ...
    def reset(self, *, seed: Seed = None, options: Optional[Dict[str, Any]] = None) -> Tuple[F32, Dict[str, Any]]: ...
    def step(self, actions: npt.ArrayLike) -> Tuple[F32, F32, Bools, Bools, Dict[str, Any]]: ...
    def step_into(self, actions: npt.ArrayLike, out: StepBuffers) -> StepBuffers: ...
    def make_buffers(self) -> StepBuffers: ...
    def get_state(self, env_idx: Optional[Sequence[int]] = None) -> Dict[str, np.ndarray]: ...
    def set_state(self, state: Dict[str, np.ndarray], env_idx: Optional[Sequence[int]] = None) -> F32: ...
    def get_params(self, env_idx: Optional[Sequence[int]] = None) -> Dict[str, F32]: ...
    def set_params(self, params: Dict[str, npt.ArrayLike], env_idx: Optional[Sequence[int]] = None) -> None: ...
    def render(self) -> None: ...
    def demo_actions(self) -> F32: ...
    def bench_rust(self, steps: int, seed: int = 0) -> float: ...

class DemoPolicy:
    def __init__(self, env: Union[VecEnv, "Env", gym.Env]) -> None: ...
    def __call__(self, obs: Any = None) -> F32: ...

class Env(gym.Env[F32, F32]):
    def __init__(
        self,
        backend: str = "cpu",
        adapter: str = "hardware",
        config: Config = None,
        preset: Optional[str] = None,
        seed: int = 0,
        render_mode: Optional[str] = None,
        rerun_path: Optional[Union[str, PathLike]] = None,
        rerun_connect: Optional[str] = None,
        max_episode_steps: Optional[int] = None,
    ) -> None: ...
    @property
    def vec(self) -> VecEnv: ...
    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None) -> Tuple[F32, Dict[str, Any]]: ...
    def step(self, action: npt.ArrayLike) -> Tuple[F32, float, bool, bool, Dict[str, Any]]: ...
    def demo_actions(self) -> F32: ...
    def render(self) -> None: ...
    def close(self) -> None: ...
