# Package the generated famnn_axi.v as a Vivado IP (component.xml) with ipx::package_project.
#
# NOT RUN BY THE PROJECT: Vivado is not available on famnn's machines, so this script is untested.
#
# Usage:
#   vivado -mode batch -source build/xilinx/package_ip.tcl -tclargs DIR [PART]
# DIR holds famnn_axi.v, famnn_axi.h and registers.md (from `famnn verilog --out DIR`). The IP goes
# to DIR/ip (vendor famnn, library nn, name famnn_axi, version 1.0). The AXI4-Lite, AXI4-Stream,
# clock and reset interfaces are inferred from the ports' X_INTERFACE_INFO and
# X_INTERFACE_PARAMETER attributes; the checks at the end fail the run if one was not.

set vdir [file normalize [lindex $argv 0]]
set part [lindex $argv 1]
if {$part eq ""} { set part xc7z020clg400-1 }
set ipdir [file join $vdir ip]
file mkdir $ipdir

create_project -force -in_memory famnn_axi_pkg
set_property part $part [current_project]
read_verilog [file join $vdir famnn_axi.v]
set_property top famnn_axi [current_fileset]
update_compile_order -fileset sources_1

ipx::package_project -root_dir $ipdir -vendor famnn -library nn -taxonomy /UserIP \
    -import_files -set_current true -force
set core [ipx::current_core]
set_property name famnn_axi $core
set_property display_name "famnn_axi (Fuzzy ARTMAP navigation controller)" $core
set_property description "famnn_nav behind AXI4-Stream (observations in, decisions out) and AXI4-Lite control" $core
set_property version 1.0 $core
set_property core_revision 1 $core
set_property supported_families {zynq Production artix7 Production kintex7 Production zynquplus Production} $core

# The register map as a memory map of S_AXI (4 KiB), and the docs and C header as files of the IP.
ipx::add_memory_map S_AXI $core
set_property slave_memory_map_ref S_AXI [ipx::get_bus_interfaces S_AXI -of_objects $core]
set block [ipx::add_address_block REGS [ipx::get_memory_maps S_AXI -of_objects $core]]
set_property range 4096 $block
set_property width 32 $block
foreach f {famnn_axi.h registers.md famnn_axi.md famnn_axi_regs.py} {
    if {[file exists [file join $vdir $f]]} {
        file copy -force [file join $vdir $f] [file join $ipdir $f]
    }
}

foreach busif {S_AXI S_AXIS M_AXIS aclk aresetn} {
    if {[llength [ipx::get_bus_interfaces $busif -of_objects $core]] == 0} {
        puts "famnn: ERROR: interface $busif was not inferred from the attributes"
        exit 1
    }
}
ipx::create_xgui_files $core
ipx::update_checksums $core
ipx::check_integrity $core
ipx::save_core $core
puts "famnn: packaged [file join $ipdir component.xml]"
