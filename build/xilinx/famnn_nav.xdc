# Clock constraint for famnn_nav: 100 MHz on `clk`. Untested here (no Vivado on famnn's machines).
create_clock -period 10.000 -name clk [get_ports clk]
# Out-of-context: budget half the period for the stream ports' external paths.
set_input_delay -clock clk 5.000 [get_ports -filter {DIRECTION == IN && NAME != clk}]
set_output_delay -clock clk 5.000 [get_ports -filter {DIRECTION == OUT}]
