# Shared implementation steps of famnn_nav.tcl and famnn_axi.tcl (sourced, not run alone).
#
# NOT RUN BY THE PROJECT: Vivado is not available on famnn's machines, so this script is untested.
#
# Expects: $top, $vdir, $part, $here set by the caller. Synthesises out of context, implements
# with phys_opt_design, writes the reports, and exits with status 1 when the worst setup (WNS) or
# hold (WHS) slack is negative, so that a CI job or make fails on a timing miss.

read_verilog [file join $vdir $top.v]
read_xdc -mode out_of_context [file join $here $top.xdc]
synth_design -top $top -part $part -mode out_of_context
opt_design
place_design
phys_opt_design
route_design
report_utilization -file [file join $vdir vivado_${top}_utilization.rpt]
report_timing_summary -max_paths 10 -report_unconstrained -file [file join $vdir vivado_${top}_timing.rpt]
report_methodology -file [file join $vdir vivado_${top}_methodology.rpt]
report_drc -file [file join $vdir vivado_${top}_drc.rpt]
write_checkpoint -force [file join $vdir ${top}_routed.dcp]

set wns [get_property SLACK [get_timing_paths -max_paths 1 -nworst 1 -setup]]
set whs [get_property SLACK [get_timing_paths -max_paths 1 -nworst 1 -hold]]
puts "famnn: $top on $part: WNS $wns ns, WHS $whs ns"
if {$wns eq "" || $wns < 0 || $whs eq "" || $whs < 0} {
    puts "famnn: ERROR: timing not met (or not constrained) for $top"
    exit 1
}
