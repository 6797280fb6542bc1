# Clock constraint for famnn_nav: 100 MHz on `clk`. Untested here (no Vivado on famnn's machines).
create_clock -period 10.000 -name clk [get_ports clk]
# Out-of-context I/O budgets for a core inside a larger design on the same clock: the neighbour
# drives the inputs from a register (clock-to-out plus routing, about 2 ns) and captures the
# outputs in a register (setup plus routing, about 1 ns). famnn_nav's outputs and i__ready come
# from registers, and its inputs go only to registers, so both leave most of the period inside.
set_input_delay -clock clk 2.000 [get_ports -filter {DIRECTION == IN && NAME != clk}]
set_output_delay -clock clk 1.000 [get_ports -filter {DIRECTION == OUT}]
# rst is a quasi-static synchronous reset from a registered source.
set_false_path -from [get_ports rst]
