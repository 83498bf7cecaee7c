"""What goes to the carrier and to a design review: firmware export, the HTML report and the
matplotlib figures (plotting draws results it is given)."""
