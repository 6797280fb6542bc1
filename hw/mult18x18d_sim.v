// A behavioural model of the Lattice ECP5 MULT18X18D as famnn.hw.dsp.Multiplier uses it, for
// simulation and lint only (Yosys ships the primitive as a black box; synthesis and nextpnr use
// their own). Modelled: P = A x B, each operand signed when its SIGNEDx pin is high, and the input
// A, input B and output registers, each bypassed (REG_*_CLK = "NONE") or clocked by CLK0 with
// clock enable CE0 and synchronous reset RST0 (the reset wins over the enable, as an Amaranth
// register's). Any other configuration stops the simulation: it is not modelled. The C port, the
// shift chains and the pipeline register are not modelled (Multiplier ties them off).
`default_nettype none
module MULT18X18D (
    input wire A0, A1, A2, A3, A4, A5, A6, A7, A8, A9, A10, A11, A12, A13, A14, A15, A16, A17,
    input wire B0, B1, B2, B3, B4, B5, B6, B7, B8, B9, B10, B11, B12, B13, B14, B15, B16, B17,
    input wire C0, C1, C2, C3, C4, C5, C6, C7, C8, C9, C10, C11, C12, C13, C14, C15, C16, C17,
    input wire SRIA0, SRIA1, SRIA2, SRIA3, SRIA4, SRIA5, SRIA6, SRIA7, SRIA8, SRIA9, SRIA10, SRIA11, SRIA12, SRIA13, SRIA14, SRIA15, SRIA16, SRIA17,
    input wire SRIB0, SRIB1, SRIB2, SRIB3, SRIB4, SRIB5, SRIB6, SRIB7, SRIB8, SRIB9, SRIB10, SRIB11, SRIB12, SRIB13, SRIB14, SRIB15, SRIB16, SRIB17,
    input wire SIGNEDA, SIGNEDB, SOURCEA, SOURCEB,
    input wire CLK0, CLK1, CLK2, CLK3, CE0, CE1, CE2, CE3, RST0, RST1, RST2, RST3,
    output wire P0, P1, P2, P3, P4, P5, P6, P7, P8, P9, P10, P11, P12, P13, P14, P15, P16, P17, P18, P19, P20, P21, P22, P23, P24, P25, P26, P27, P28, P29, P30, P31, P32, P33, P34, P35
);
    parameter REG_INPUTA_CLK = "NONE";
    parameter REG_INPUTA_CE = "CE0";
    parameter REG_INPUTA_RST = "RST0";
    parameter REG_INPUTB_CLK = "NONE";
    parameter REG_INPUTB_CE = "CE0";
    parameter REG_INPUTB_RST = "RST0";
    parameter REG_INPUTC_CLK = "NONE";
    parameter REG_PIPELINE_CLK = "NONE";
    parameter REG_OUTPUT_CLK = "NONE";
    parameter REG_OUTPUT_CE = "CE0";
    parameter REG_OUTPUT_RST = "RST0";
    parameter RESETMODE = "SYNC";
    /* verilator lint_off UNUSEDPARAM */
    parameter GSR = "ENABLED";  // the global set/reset at configuration: not modelled
    /* verilator lint_on UNUSEDPARAM */
    wire [17:0] a = {A17, A16, A15, A14, A13, A12, A11, A10, A9, A8, A7, A6, A5, A4, A3, A2, A1, A0};
    wire [17:0] b = {B17, B16, B15, B14, B13, B12, B11, B10, B9, B8, B7, B6, B5, B4, B3, B2, B1, B0};
    reg [17:0] a_q = 18'd0, b_q = 18'd0;
    reg [35:0] p_q = 36'd0;
    reg sa_q = 1'b0, sb_q = 1'b0;
    localparam RA = REG_INPUTA_CLK == "CLK0", RB = REG_INPUTB_CLK == "CLK0", RP = REG_OUTPUT_CLK == "CLK0";
    wire [17:0] a_m = RA ? a_q : a;
    wire [17:0] b_m = RB ? b_q : b;
    wire sa = RA ? sa_q : SIGNEDA;
    wire sb = RB ? sb_q : SIGNEDB;
    // Each operand extended to 36 bits by its own sign pin; the low 36 bits of the product.
    wire [35:0] a_x = {{18{sa & a_m[17]}}, a_m};
    wire [35:0] b_x = {{18{sb & b_m[17]}}, b_m};
    wire [35:0] product = a_x * b_x;
    always @(posedge CLK0) begin
        if (RST0) begin
            a_q <= 18'd0; b_q <= 18'd0; sa_q <= 1'b0; sb_q <= 1'b0; p_q <= 36'd0;
        end else if (CE0) begin
            a_q <= a; b_q <= b; sa_q <= SIGNEDA; sb_q <= SIGNEDB; p_q <= product;
        end
    end
    wire [35:0] p = RP ? p_q : product;
    assign {P35, P34, P33, P32, P31, P30, P29, P28, P27, P26, P25, P24, P23, P22, P21, P20, P19, P18, P17, P16, P15, P14, P13, P12, P11, P10, P9, P8, P7, P6, P5, P4, P3, P2, P1, P0} = p;
    initial begin
        if (!((REG_INPUTA_CLK == "NONE" || (RA && REG_INPUTA_CE == "CE0" && REG_INPUTA_RST == "RST0"))
              && (REG_INPUTB_CLK == "NONE" || (RB && REG_INPUTB_CE == "CE0" && REG_INPUTB_RST == "RST0"))
              && (REG_OUTPUT_CLK == "NONE" || (RP && REG_OUTPUT_CE == "CE0" && REG_OUTPUT_RST == "RST0"))
              && REG_INPUTC_CLK == "NONE" && REG_PIPELINE_CLK == "NONE" && RESETMODE == "SYNC")) begin
            $display("MULT18X18D model: configuration not modelled (%m)");
            $finish;
        end
    end
    // Ports the model leaves unread (C, shift chains, the other clocks).
    wire _unused = &{1'b0, {C17, C16, C15, C14, C13, C12, C11, C10, C9, C8, C7, C6, C5, C4, C3, C2, C1, C0}, {SRIA17, SRIA16, SRIA15, SRIA14, SRIA13, SRIA12, SRIA11, SRIA10, SRIA9, SRIA8, SRIA7, SRIA6, SRIA5, SRIA4, SRIA3, SRIA2, SRIA1, SRIA0}, {SRIB17, SRIB16, SRIB15, SRIB14, SRIB13, SRIB12, SRIB11, SRIB10, SRIB9, SRIB8, SRIB7, SRIB6, SRIB5, SRIB4, SRIB3, SRIB2, SRIB1, SRIB0},
                     SOURCEA, SOURCEB, CLK1, CLK2, CLK3, CE1, CE2, CE3, RST1, RST2, RST3, 1'b0};
endmodule
`default_nettype wire
