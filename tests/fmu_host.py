"""A minimal fmpy host for component tests: one FMU2Slave with its log captured."""
from ctypes import byref
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy


class Instance:
    """One fmpy FMU2Slave instance with its log messages captured."""

    def __init__(self, fmu_path: Path, unzip_dir: Path, name: str = "instance"):
        self.description = read_model_description(str(fmu_path))
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.unzip_dir = unzip_dir
        self.messages: list[str] = []
        self.statuses: list[int] = []
        self.callbacks = self._callbacks()
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=self.description.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)

    def _callbacks(self):
        def logger(component, instance_name, status, category, message):
            self.messages.append(message.decode())
            self.statuses.append(status)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(callbacks))
        return callbacks

    def set(self, **values):
        for name, value in values.items():
            v = self.variables[name]
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[v.type]
            setter([v.valueReference], [value])

    def get_reals(self, names) -> list[float]:
        return self.fmu.getReal([self.variables[n].valueReference for n in names])

    def get_string(self, name) -> str:
        return self.fmu.getString([self.variables[name].valueReference])[0].decode()

    def initialize(self, **parameters):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(**parameters)
        self.fmu.exitInitializationMode()

    @property
    def log(self) -> str:
        return "\n".join(self.messages)

    def get(self, name):
        v = self.variables[name]
        getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                  "Boolean": self.fmu.getBoolean}[v.type]
        return getter([v.valueReference])[0]

    def close(self):
        release(self.fmu, fatal=FMI2_FATAL in self.statuses)


FMI2_FATAL = 4


def release(fmu: FMU2Slave, fatal: bool = False):
    """Free an instance the way the master does: never after fmi2Fatal (FMI 2.0), and never unload the shared
    library (fmpy's freeInstance() does; objects it created may still be alive)."""
    if not fatal:
        fmu.fmi2FreeInstance(fmu.component)
