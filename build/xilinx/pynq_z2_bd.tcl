# A block design for the PYNQ-Z2 (Zynq-7020): PS, AXI DMA and famnn_axi; bitstream and .hwh for PYNQ.
#
# NOT RUN BY THE PROJECT: Vivado is not available on famnn's machines, so this script is untested.
#
# Usage (after package_ip.tcl):
#   vivado -mode batch -source build/xilinx/pynq_z2_bd.tcl -tclargs DIR
# DIR holds ip/ (from package_ip.tcl). Writes DIR/pynq_z2/famnn.bit and famnn.hwh, which
# pynq.Overlay("famnn.bit") loads; famnn.hw.driver.PynqTransport then finds overlay.famnn_axi_0 and
# overlay.axi_dma_0. Exit status 1 when the routed design misses timing.

set vdir [file normalize [lindex $argv 0]]
set proj [file join $vdir pynq_z2]
create_project -force famnn_pynq_z2 $proj -part xc7z020clg400-1
set_property ip_repo_paths [file join $vdir ip] [current_project]
update_ip_catalog
create_bd_design famnn

# Processing system: DDR and fixed IO from the board preset if the PYNQ-Z2 board files are
# installed, FCLK_CLK0 at 100 MHz, one HP port for the DMA's memory side.
set ps [create_bd_cell -type ip -vlnv xilinx.com:ip:processing_system7:5.5 ps7]
apply_bd_automation -rule xilinx.com:bd_rule:processing_system7 \
    -config {make_external "FIXED_IO, DDR" apply_board_preset "1"} $ps
set_property -dict [list CONFIG.PCW_FPGA0_PERIPHERAL_FREQMHZ {100} CONFIG.PCW_USE_S_AXI_HP0 {1}] $ps

set core [create_bd_cell -type ip -vlnv famnn:nn:famnn_axi:1.0 famnn_axi_0]

# AXI DMA, simple mode (no scatter-gather), 256-bit streams to match famnn_axi's 32-byte beats,
# a 23-bit buffer-length register (frames up to 8 MiB), 64-bit memory side for HP0.
set dma [create_bd_cell -type ip -vlnv xilinx.com:ip:axi_dma:7.1 axi_dma_0]
set_property -dict [list \
    CONFIG.c_include_sg {0} \
    CONFIG.c_sg_length_width {23} \
    CONFIG.c_m_axi_mm2s_data_width {64} \
    CONFIG.c_m_axis_mm2s_tdata_width {256} \
    CONFIG.c_m_axi_s2mm_data_width {64} \
    CONFIG.c_mm2s_burst_size {16} \
    CONFIG.c_s2mm_burst_size {16}] $dma

connect_bd_intf_net [get_bd_intf_pins axi_dma_0/M_AXIS_MM2S] [get_bd_intf_pins famnn_axi_0/S_AXIS]
connect_bd_intf_net [get_bd_intf_pins famnn_axi_0/M_AXIS] [get_bd_intf_pins axi_dma_0/S_AXIS_S2MM]

# Register ports (famnn_axi's S_AXI, the DMA's S_AXI_LITE) from the PS's GP0, memory ports to HP0.
apply_bd_automation -rule xilinx.com:bd_rule:axi4 \
    -config {Master "/ps7/M_AXI_GP0" Clk "Auto"} [get_bd_intf_pins famnn_axi_0/S_AXI]
apply_bd_automation -rule xilinx.com:bd_rule:axi4 \
    -config {Master "/ps7/M_AXI_GP0" Clk "Auto"} [get_bd_intf_pins axi_dma_0/S_AXI_LITE]
apply_bd_automation -rule xilinx.com:bd_rule:axi4 \
    -config {Slave "/ps7/S_AXI_HP0" Clk "Auto"} [get_bd_intf_pins axi_dma_0/M_AXI_MM2S]
apply_bd_automation -rule xilinx.com:bd_rule:axi4 \
    -config {Slave "/ps7/S_AXI_HP0" Clk "Auto"} [get_bd_intf_pins axi_dma_0/M_AXI_S2MM]
# famnn_axi's clock and reset: the same FCLK_CLK0 and its peripheral reset as the interconnect.
connect_bd_net [get_bd_pins ps7/FCLK_CLK0] [get_bd_pins famnn_axi_0/aclk]
connect_bd_net [get_bd_pins rst_ps7_100M/peripheral_aresetn] [get_bd_pins famnn_axi_0/aresetn]

assign_bd_address
validate_bd_design
save_bd_design

make_wrapper -files [get_files famnn.bd] -top -import
set_property top famnn_wrapper [current_fileset]
launch_runs impl_1 -to_step write_bitstream -jobs 2
wait_on_run impl_1
open_run impl_1
report_timing_summary -file [file join $proj timing.rpt]
report_methodology -file [file join $proj methodology.rpt]
report_drc -file [file join $proj drc.rpt]
set wns [get_property STATS.WNS [get_runs impl_1]]
set whs [get_property STATS.WHS [get_runs impl_1]]
file copy -force [glob [file join $proj famnn_pynq_z2.runs impl_1 *.bit]] [file join $proj famnn.bit]
file copy -force [glob [file join $proj famnn_pynq_z2.gen sources_1 bd famnn hw_handoff famnn.hwh]] \
    [file join $proj famnn.hwh]
puts "famnn: PYNQ-Z2 design: WNS $wns ns, WHS $whs ns"
if {$wns < 0 || $whs < 0} { puts "famnn: ERROR: timing not met"; exit 1 }
