# Non-project Vivado flow for the generated famnn_nav.v.
#
# NOT RUN BY THE PROJECT: Vivado is not available on famnn's machines, so this script is
# untested. It is the hand-written part of the Xilinx flow; the Verilog it reads is generated
# by `famnn verilog --out DIR`.
#
# Usage:
#   vivado -mode batch -source build/xilinx/famnn_nav.tcl -tclargs DIR [PART]
# DIR holds famnn_nav.v (default build/demo/verilog); PART defaults to an Artix-7 35T.
# Exit status 1 when setup or hold slack is negative (impl_common.tcl).
#
# The design is synthesised out of context: its 290 port bits are a datapath interface to be
# wrapped by the user's system, not pins of a package.

set vdir [lindex $argv 0]
if {$vdir eq ""} { set vdir build/demo/verilog }
set part [lindex $argv 1]
if {$part eq ""} { set part xc7a35tcsg324-1 }
set here [file dirname [file normalize [info script]]]
set top famnn_nav
source [file join $here impl_common.tcl]
