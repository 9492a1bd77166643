"""The paper study (Saxena & Dewangan, Section 5) beside the product: the comparison sweep
(`sweep`), its tables and statistics (`tables`), figures (`figures`), the paper's own numbers
(`paper`) and deterministic shortest-path references (`reference`). It imports planner and
missions; planner never imports it. `gcs compare` is its command line."""
