# Non-project Vivado flow for the generated IP core famnn_axi.v, out of context.
#
# NOT RUN BY THE PROJECT: Vivado is not available on famnn's machines, so this script is untested.
#
# Usage:
#   vivado -mode batch -source build/xilinx/famnn_axi.tcl -tclargs DIR [PART]
# DIR holds famnn_axi.v (from `famnn verilog --out DIR`); PART defaults to the PYNQ-Z2's Zynq-7020.
# Exit status 1 when setup or hold slack is negative (impl_common.tcl).

set vdir [lindex $argv 0]
if {$vdir eq ""} { set vdir build/demo/verilog }
set part [lindex $argv 1]
if {$part eq ""} { set part xc7z020clg400-1 }
set here [file dirname [file normalize [info script]]]
set top famnn_axi
source [file join $here impl_common.tcl]
