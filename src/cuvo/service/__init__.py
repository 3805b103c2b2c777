"""The run service: VO over one input written once. `cuvo run`, `cuvo demo`, `cuvo report` and `cuvo.VO` fill
its `RunOptions` (`cuvo.service.options`) and call `run_vo` (`cuvo.service.run`)."""
