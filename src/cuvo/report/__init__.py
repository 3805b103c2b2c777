"""Reports: multi-sequence tables (`tables`, the paper's Tables I, II, IV), figures (`figures`, Fig. 9-like;
`trajectory_plot`, the `cuvo eval --plot` figure; `flow_viz`, flow colour coding) and resource profiles
(`profile`, Table V). Modules are imported on use (matplotlib is loaded only by the figure modules)."""
