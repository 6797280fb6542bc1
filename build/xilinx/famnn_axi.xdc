# famnn_axi out of context: 100 MHz on aclk. Untested here (no Vivado on famnn's machines).
# In a block design the clock comes from the PS or a clocking wizard and these I/O budgets are
# replaced by the real paths to the AXI interconnect and the DMA.
create_clock -period 10.000 -name aclk [get_ports aclk]
# Neighbours (interconnect, DMA) on the same clock drive from registers and capture in registers.
set_input_delay -clock aclk 2.000 [get_ports -filter {DIRECTION == IN && NAME != aclk}]
set_output_delay -clock aclk 1.000 [get_ports -filter {DIRECTION == OUT}]
